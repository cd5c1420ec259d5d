"""The application above the services: the ``auv-mission`` command and its figures."""
