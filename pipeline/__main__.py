"""`python -m pipeline [overrides]`: one run of the study (see conf/config.yaml and the README)."""

from pipeline.cli import main

if __name__ == "__main__":
    main()
