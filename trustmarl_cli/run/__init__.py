"""Running jobs: the executor, its worker pools, the job runner and the Parquet store (the episode loop
is `trustmarl_cli.episode`).

Kept empty on purpose: importing `trustmarl_cli.run.store` must not pull in
libsumo or joblib, so each submodule is imported by name where it is needed.
"""
