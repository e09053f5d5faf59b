"""Prompt–motion alignment: a behaviour recogniser over extracted trajectories and the gate built on it."""
