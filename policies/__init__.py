"""PPO lift policies: training code, configs and the shipped trained policies."""
