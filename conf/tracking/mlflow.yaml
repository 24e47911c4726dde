# MLflow tracking: the local SQLite store at the repo root unless uri says otherwise.
enabled: true
uri: sqlite:///mlflow.db
experiment: action-space-study
