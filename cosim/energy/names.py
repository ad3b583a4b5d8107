"""One display name per energy strategy, used by energy.csv's ``strategy`` ids, the CLI, Tables III/IV
and Figs. 9-12 alike (the id is the name in lower case, with ``_`` for ``-``)."""

LABELS = {"rl": "RL", "rl_paper": "RL-paper", "mpc_ems": "MPC-EMS", "dp": "DP", "rule": "Rule"}
DESCRIPTIONS = {"rl": "RL: the design that reaches the DP (engine state, speed state, equivalent fuel)",
                "rl_paper": "RL-paper: the paper's state (SOC, demand), reward and 10 000-transition schedule",
                "mpc_ems": "MPC-EMS: receding-horizon benchmark of the paper's ref. [28]",
                "dp": "DP: the optimum of the same problem (known trace)",
                "rule": "Rule: charge-sustaining thermostat"}


def label(strategy: str) -> str:
    return LABELS.get(strategy, strategy)
