# What every action space extends (defaults: [_base]); the schema is ActionSpaceConfig and the base
# space's Params in pipeline/control/action_spaces.py. A space's file states only its own values:
# a base space its name and parameters, a delta space (defaults: [<its base space>]) its name,
# integrator and c, and any of its base's parameters it changes.
name: ???
base: ???
integrator: none
