"""Reading rerun recordings back in tests (rerun-sdk 0.41: `rerun.chunk.RrdReader`), shared by the rerun tests."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pytest
from rerun.chunk import RrdReader


@pytest.fixture(autouse=True)
def private_home(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch):
    # Nothing here may touch the user's rerun configuration (analytics): HOME points elsewhere, and stays rerun-free.
    home = tmp_path_factory.mktemp("home")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_CONFIG_HOME", str(home / ".config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(home / ".local" / "share"))
    yield
    assert not (home / ".config" / "rerun").exists() and not (home / ".local" / "share" / "rerun").exists()


def read(path: Path) -> dict[str, list]:
    out: dict[str, list] = defaultdict(list)
    for chunk in RrdReader(path).stream().collect().stream():
        out[chunk.entity_path.lstrip("/")].append(chunk)
    return out


def view_queries(path: Path, store_index: int | None = None) -> list[tuple[str, list[str]]]:
    """(origin, content rules) of every view in the recording's blueprints (or in the `store_index`-th only: a
    recorder that sends a blueprint once it knows the run leaves it beside the file's default one)."""
    reader = RrdReader(path)
    origins: dict[str, str] = {}
    rules: dict[str, list[str]] = {}
    stores = list(reader.blueprints())
    for store in stores if store_index is None else [stores[store_index]]:
        for chunk in reader.stream(store=store).collect().stream():
            rb = chunk.to_record_batch()
            parts = chunk.entity_path.strip("/").split("/")
            if parts[0] != "view":
                continue
            if "ViewBlueprint:space_origin" in rb.schema.names:
                origins[parts[1]] = rb.column("ViewBlueprint:space_origin").to_pylist()[-1][0]
            if "ViewContents:query" in rb.schema.names:
                rules[parts[1]] = rb.column("ViewContents:query").to_pylist()[-1]
    return [(origins.get(v, "/"), q) for v, q in rules.items()]


def _matches(rule: str, origin: str, entities: set[str]) -> list[str]:
    """The entities a view filter rule selects (rerun matches whole paths, or `/**` subtrees only)."""
    rule = rule.lstrip("+ ").replace("$origin", origin.strip("/")).strip("/")
    assert "*" not in rule.removesuffix("/**"), f"unsupported wildcard in view filter {rule!r}"
    if rule.endswith("/**"):
        base = rule.removesuffix("/**").strip("/")
        return [e for e in entities if not base or e == base or e.startswith(base + "/")]
    return [e for e in entities if e == rule]


def assert_views_show_data(path: Path, entities: set[str], unshown: set[str] = frozenset()) -> None:
    """The recording holds one blueprint (the one its viewer shows; the file records no order between two), every rule
    of its views selects a logged entity, and every logged entity but `unshown` is in some view."""
    assert len(RrdReader(path).blueprints()) == 1, "a recording with more than one blueprint"
    views = view_queries(path)
    assert views, "no views in the blueprint"
    shown: set[str] = set()
    for origin, rules in views:
        for rule in rules:
            hits = _matches(rule, origin, entities)
            assert hits, f"view at {origin!r}: its rule {rule!r} matches nothing logged"
            shown.update(hits)
    hidden = {e for e in entities - shown if not e.startswith("__")} - set(unshown)  # "__properties": rerun's own
    assert not hidden, f"logged but in no view: {sorted(hidden)}"
