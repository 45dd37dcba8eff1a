"""The top floor: the `atc-irl` commands, each a module with `run(command)` that reads its
settings from its dataclass (irl/commands/options.py), calls the libraries below (atc_env,
planners, irl) and prints and writes what they return. `cli.main` is the entry point.
Nothing is imported here.
"""
