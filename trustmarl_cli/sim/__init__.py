"""The only package that talks to SUMO: network build, the libsumo session, state reads and commands."""
