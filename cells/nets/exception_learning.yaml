# Seed 001's loop (Fig. 2) as a subnet: a failure comes in (the token carries each sensor's
# wrench at the failure, `failure_wrench`); its context is looked up among the stored strategies:
#   within h   -> generalise by LWR and execute, insert; count the outcome for the strategies
#                 it was weighted from; on a failure roll back to where it failed and
#   none close -> ask for a demonstration, store it, insert.
# At most one demonstration per failure. Outcomes: `solved` or `unsolved`. Where the policy
# knows the failure's label path (a `context` guard: `path`, e.g. [x, x-, 6]), strategies are
# stored with it and looked up among those whose path starts with `labels` (e.g. [x, x-]);
# empty lists: by the context vector alone. The cell file's
# `learning:` block names the store and h (docs/learning.md); the actions are its skill
# instances: recall (recall_strategy), demonstrate (demonstration: the sim operator or cell teach),
# count (strategy_outcome), insert, lift (retract), back (move_to), press (move_max).
net: exception_learning
uses:
  events: [skill.done, skill.failed]
  actions: [recall, demonstrate, count, insert, lift, back, press]
places:
  l0_recall: {tokens: 1, action: {name: recall, params: {wrench: "=token.failure_wrench", labels: "=token.labels"}}}
  l1_insert: {action: insert}
  l2_count: {action: {name: count, params: {strategies: "=token.used", success: "=token.ok"}}}
  l3_lift: {action: lift}
  l4_back: {action: {name: back, params: {pose: "=token.above_failure"}}}
  l5_press: {action: press}
  l6_demonstrate: {action: {name: demonstrate, params: {context: "=token.context", labels: "=token.path", seed: "=cycle"}}}
  l7_insert: {action: insert}
  solved: {final: solved}
  unsolved: {final: unsolved}
transitions:
  l_generalised:                      # a strategy within h, generalised and executed
    in: [l0_recall]
    out: [l1_insert]
    on: skill.done
    guard: "event.found"
    set: {used: "event.strategies", context: "event.context", above_failure: "[event.start[0], event.start[1], event.start[2] + 0.015, event.start[3], event.start[4], event.start[5], event.start[6]]"}
  l_unknown:                          # none close enough: ask for a demonstration
    in: [l0_recall]
    out: [l6_demonstrate]
    on: skill.done
    guard: "not event.found"
    set: {context: "event.context"}
  l_strategy_failed:                  # its execution hit the force guard
    in: [l0_recall]
    out: [l2_count]
    on: skill.failed
    guard: "len(event.strategies) > 0"
    set: {used: "event.strategies", context: "event.context", ok: "False", above_failure: "[event.start[0], event.start[1], event.start[2] + 0.015, event.start[3], event.start[4], event.start[5], event.start[6]]"}
  l_recall_failed: {in: [l0_recall], out: [unsolved], on: skill.failed, guard: "len(event.strategies) == 0"}
  l_in: {in: [l1_insert], out: [l2_count], on: skill.done, guard: "event.inserted", set: {ok: "True"}}
  l_jam: {in: [l1_insert], out: [l2_count], on: skill.done, guard: "not event.inserted", set: {ok: "False"}}
  l_insert_failed: {in: [l1_insert], out: [l2_count], on: skill.failed, set: {ok: "False"}}
  l_counted_success: {in: [l2_count], out: [solved], on: skill.done, guard: "token.ok"}
  l_counted_failure: {in: [l2_count], out: [l3_lift], on: skill.done, guard: "not token.ok"}
  l_lifted: {in: [l3_lift], out: [l4_back], on: skill.done}
  l_back: {in: [l4_back], out: [l5_press], on: skill.done}
  l_pressed: {in: [l5_press], out: [l6_demonstrate], on: skill.done, guard: "event.contact"}
  l_no_contact: {in: [l5_press], out: [unsolved], on: skill.done, guard: "not event.contact"}
  l_demonstrated: {in: [l6_demonstrate], out: [l7_insert], on: skill.done}
  l_taught_in: {in: [l7_insert], out: [solved], on: skill.done, guard: "event.inserted"}
  l_taught_jam: {in: [l7_insert], out: [unsolved], on: skill.done, guard: "not event.inserted"}
  # a skill that fails (a count not stored, a motion refused or timed out) ends the attempt
  lf2: {in: [l2_count], out: [unsolved], on: skill.failed}
  lf3: {in: [l3_lift], out: [unsolved], on: skill.failed}
  lf4: {in: [l4_back], out: [unsolved], on: skill.failed}
  lf5: {in: [l5_press], out: [unsolved], on: skill.failed}
  lf6: {in: [l6_demonstrate], out: [unsolved], on: skill.failed}
  lf7: {in: [l7_insert], out: [unsolved], on: skill.failed}
