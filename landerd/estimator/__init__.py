"""landerd.estimator"""
