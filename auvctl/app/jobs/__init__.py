"""The jobs of the run commands: what each does between its checks and its report."""
