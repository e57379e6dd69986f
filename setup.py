"""Ships models/ inside the wheel as the data package `tasks.models`; everything else is in pyproject.toml.

Data folders without `__init__.py` (models/robosapien, tasks/hardware/lircd, ...) are listed as namespace packages, the
way setuptools expects package data in them to be declared.
"""

from setuptools import find_namespace_packages, setup

_NOT_PACKAGES = ["*__pycache__*", "*.egg-info*"]
_CODE = find_namespace_packages(include=["tasks*", "imitq*", "robosapien_io*"], exclude=_NOT_PACKAGES)
_MODELS = ["tasks.models"] + [f"tasks.models.{p}" for p in find_namespace_packages("models", exclude=_NOT_PACKAGES)]

setup(
    packages=_CODE + _MODELS,
    package_dir={"tasks.models": "models"},
)
