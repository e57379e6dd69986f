"""What `tasks` and `imitq` share (neither may import the other): file writing, `robosapien_io.atomic`; the names of
new rerun recordings, `robosapien_io.rrd`; the command lines' argument types, `robosapien_io.args`."""
