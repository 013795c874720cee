"""The episode: its setup (flock, leader, teams, task), one loop that flies it, seeding."""
