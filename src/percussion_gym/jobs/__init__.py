"""The command's jobs, each callable from Python: what ``percussion-gym`` runs once its
arguments are parsed (:mod:`percussion_gym.cli` only parses and calls)."""
