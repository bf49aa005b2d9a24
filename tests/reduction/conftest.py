from strategy_cases import mid_run_state, readme_plugin  # noqa: F401  (fixtures)
