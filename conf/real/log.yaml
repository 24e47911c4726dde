# Trajectories recorded on a physical robot by any stack, in the trajectory schema (docs/trajectories.md).
backend: log
log_path: ???               # a Parquet file in the trajectory schema
twin: {}
