"""Robot identity: the appearance bank, the Identity Consistency loss and the image encoders behind them."""
