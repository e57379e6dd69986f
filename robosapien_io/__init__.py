"""File writing shared by `tasks` and `imitq` (neither may import the other): `robosapien_io.atomic`."""
