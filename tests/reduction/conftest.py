from strategy_cases import mid_run_state  # noqa: F401  (fixtures)
