"""File writing shared by `tasks` and `imitq` (neither may import the other): `robosapien_io.atomic`, and the names of
new rerun recordings, `robosapien_io.rrd`."""
