# Trajectories recorded on a physical robot by any stack, in the trajectory schema (docs/trajectories.md).
backend: log
log_path: ???               # a Parquet file in the trajectory schema
select_top_k: null
select_seeds: [0, 1, 2, 3, 4]
gap_top_k: null
twin: {}
