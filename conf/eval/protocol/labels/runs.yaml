# Conditions named run by run, for real data: Oxford RobotCar runs carry their condition only in the date and
# time of their names. Map every run to evaluate to its condition and name the database run, e.g.
#   'eval.protocol.labels.runs={2014-12-16-18-44-24: night, 2014-11-25-09-18-32: rain}'
#   eval.protocol.labels.reference=2014-11-28-12-07-13
# or keep the mapping in a file of your own under conf/eval/protocol/labels/ and select it by name.
# Runs of the evaluation set that are not named are left out; a named run the set lacks is an error.
_target_: minklocpp.data.conditions.RunConditions
runs: ???
reference: ???
