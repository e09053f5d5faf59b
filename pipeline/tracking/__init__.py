"""The tracking gate: PPO motion-tracking policies on MuJoCo Warp (BeyondMimic's setup, our code)."""
