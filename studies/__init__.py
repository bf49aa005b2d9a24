"""Study specs, sweeps, runner, metrics, storage, reports and the CLI."""
