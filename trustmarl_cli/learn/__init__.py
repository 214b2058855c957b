"""Learning: observations (Eq 14), the LSTM encoder (Eqs 15-16), hybrid action heads, replay and
rollout stores, the four learners (MASAC, MADDPG, MAPPO, MAA2C), batched inference and checkpoints.

Only this package imports torch, and it is imported lazily from anywhere else: `config` and
`observation` are torch-free so that the environment and the controllers can build
observations without it. Nothing here imports libsumo, typer or rich.
"""
