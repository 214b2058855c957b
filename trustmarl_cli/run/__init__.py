"""Running jobs: the episode loop, the executor and the Parquet store.

Kept empty on purpose: importing `trustmarl_cli.run.store` must not pull in
libsumo or joblib, so each submodule is imported by name where it is needed.
"""
