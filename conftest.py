"""Session-wide isolation for every test that touches DDS.

Each pytest session gets its own ROS domain and stays on the loopback interface, so that two
suites (or a demo) running on the same machine never see each other's topics.
"""

import os
import random

# Chosen before rclpy is imported anywhere in the session.
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)
