"""landerd.mission"""
