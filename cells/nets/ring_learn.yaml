# Seed 000's ring with seed 001's loop (section 4.3: "the operator demonstrated how to resume
# the operation ... when the target was displaced by the same offset again, the robot was able
# to resolve the problem. We also started the insertion procedure with a deformed part. It was
# correctly determined, and the robot placed it into the bin"). S1 presses to 10 N; the cell
# observes the outcome and the `failure_context` forest names it. A bent ring (`bad_part`)
# goes to the bin, as in nets/ring_context.yaml; any other outcome goes on to the insertion,
# and a jam hands the token, with the wrenches pressed at S1 and the label path, to the
# learning subnet (nets/exception_learning.yaml: strategies looked up among those whose path
# starts with the same direction, a demonstration stored with the whole path).
net: ring_learn
uses:
  events: [skill.done, skill.failed]
  functions: [context]
  actions: [approach, settle, observe, insert, reject_lift, to_bin, release]
places:
  s1_approach: {tokens: [{labels: [], path: []}], action: approach}
  s1_settle: {action: settle}
  s1_observe: {action: observe}
  s2_insert: {action: insert}
  s3_learn: {subnet: learning}
  s6_reject: {action: reject_lift}
  s6_to_bin: {action: to_bin}
  s6_release: {action: release}
  inserted: {final: success}
  rejected: {final: rejected}
  failed: {final: failed}
transitions:
  t1_contact: {in: [s1_approach], out: [s1_settle], on: skill.done, guard: "event.contact"}
  t1_no_contact: {in: [s1_approach], out: [failed], on: skill.done, guard: "not event.contact"}
  t1_settled: {in: [s1_settle], out: [s1_observe], on: skill.done, set: {failure_wrench: "event.wrench"}}
  t1_bad_part:
    in: [s1_observe]
    out: [s6_reject]
    on: skill.done
    guard: "context('failure_context', event.observation).path == 'bad_part'"
  t1_observed:
    in: [s1_observe]
    out: [s2_insert]
    on: skill.done
    guard: "context('failure_context', event.observation).path != 'bad_part'"
    set:
      labels: "[context('failure_context', event.observation).level[1]] + ([context('failure_context', event.observation).level[2]] if context('failure_context', event.observation).level[2] is not None else [])"
      path: "[context('failure_context', event.observation).level[1]] + ([context('failure_context', event.observation).level[2]] if context('failure_context', event.observation).level[2] is not None else []) + ([context('failure_context', event.observation).level[3]] if context('failure_context', event.observation).level[3] is not None else [])"
  t2_inserted: {in: [s2_insert], out: [inserted], on: skill.done, guard: "event.inserted"}
  t2_jammed: {in: [s2_insert], out: [s3_learn], on: skill.done, guard: "not event.inserted"}
  t6_lifted: {in: [s6_reject], out: [s6_to_bin], on: skill.done}
  t6_over_bin: {in: [s6_to_bin], out: [s6_release], on: skill.done}
  t6_released: {in: [s6_release], out: [rejected], on: skill.done}
  t3_solved: {in: [s3_learn], out: [inserted], on: solved}
  t3_unsolved: {in: [s3_learn], out: [failed], on: unsolved}
  f1: {in: [s1_approach], out: [failed], on: skill.failed}
  f1b: {in: [s1_settle], out: [failed], on: skill.failed}
  f1c: {in: [s1_observe], out: [failed], on: skill.failed}
  f2: {in: [s2_insert], out: [failed], on: skill.failed}
  f6: {in: [s6_reject], out: [failed], on: skill.failed}
  f6b: {in: [s6_to_bin], out: [failed], on: skill.failed}
  f6c: {in: [s6_release], out: [failed], on: skill.failed}
subnets:
  learning: {file: exception_learning.yaml}
