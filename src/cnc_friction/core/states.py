"""
The names of a task's states, one set for the core and the graph.

A motion's (the slave's motion_state) and a learning's (the supervisor's ~/state).
"""
IDLE, EXECUTING, SUCCEEDED, ABORTED, CANCELED = (
    'IDLE', 'EXECUTING', 'SUCCEEDED', 'ABORTED', 'CANCELED')
FINAL_STATES = (SUCCEEDED, ABORTED)            # of a motion
LEARNING_FINAL_STATES = (SUCCEEDED, ABORTED, CANCELED)
