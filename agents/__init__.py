"""The agents: PPO training (``train_ppo``), CMA-ES and random search (``cmaes``),
the paired evaluation protocol (``evaluate``), listening to a policy (``listen_policy``)
and their shared helpers (``common``).

Installed with the package (``pip install -e ".[rl]"`` from a checkout); run them as
``python -m agents.train_ppo ...`` (or ``python agents/train_ppo.py ...``).
"""
