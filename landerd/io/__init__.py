"""landerd.io"""
