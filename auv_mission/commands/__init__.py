"""The ``auv-mission`` subcommands, a module per job; ``auv_mission.cli`` puts them together."""
