"""The robots: each one's sensors, the leader's and the followers' laws, the team's roles and
events, the radio baseline."""
