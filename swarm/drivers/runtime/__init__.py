"""The multi-process runtime: the world and every UAV agent as OS processes over Zenoh."""
