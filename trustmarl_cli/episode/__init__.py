"""One SUMO episode: the stepper (observe/apply), the fleet, the trust observer and `run_episode`.

It knows no job farm (`run/`) and no trainer (`train/`): both drive it. Kept
empty on purpose, so each submodule is imported by name where it is needed.
"""
