# A lockstep participant's word to physics_sim, on topic sim/lockstep (docs/lockstep.md).
# READY: connected and waiting for the world to start (header stamp zero).
# DONE: finished its work for the sim instant of the header stamp.
# The node that commands the wheels answers each instant with its wheel_rpm/command (stamped
# with that instant) instead of DONE; it names itself COMMANDER in its READY.
uint8 READY = 0
uint8 DONE = 1
string COMMANDER = "wheel_rpm/command"

std_msgs/Header header
string participant
uint8 kind
# In READY: physics_sim holds every instant until this participant has answered it.
bool answers_each_instant
# In READY from a node that records the others (the recorder): lists_heard true, and heard
# names the participants whose READY it has heard (and so whose publishers it has matched).
# physics_sim starts the world only once it names every other participant that said READY:
# a recorder that had not yet discovered the supervisor lost the flight's first second.
bool lists_heard
string[] heard
