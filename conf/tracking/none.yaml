enabled: false
uri: sqlite:///mlflow.db
experiment: action-space-study
