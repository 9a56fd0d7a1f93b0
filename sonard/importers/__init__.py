"""Importers of foreign recordings (CARMEN logs, range tables, ROS bags) into recorded cycles."""
