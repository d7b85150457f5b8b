"""Pick policies that need no learning (the scripted expert, a random baseline)."""
