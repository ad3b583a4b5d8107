"""Commands behind the CLI (`cosim scenario`, the run pool of a scenario, console tables)."""
