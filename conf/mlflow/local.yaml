# The embedded local store. MLFLOW_TRACKING_URI, when set, wins over the default.
defaults:
  - /schema/mlflow@_here_: mlflow
  - _self_

tracking_uri: null               # null: $MLFLOW_TRACKING_URI, else sqlite:///runs/mlflow.db
artifact_root: runs/artifacts
experiment: auvctl
log_figures: true
log_timeseries: true
timeout_s: 60                    # the longest one call to the store may take
