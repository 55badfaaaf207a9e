"""landerd.sim"""
