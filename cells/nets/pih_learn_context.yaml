# Seed 000's section 4.3 in the cell: seed 001's straight insertion (nets/pih_learn.yaml) whose
# failure also gets a label path. After S1 presses to 10 N the cell observes the outcome (a
# camera snapshot and the wrenches: the state seed 000's campaign records) and the
# `failure_context` forest names it (x/x-/6); on a jam the learning subnet looks up the stored
# strategies whose path starts with the same direction (x, x-: `labels`) and stores a new
# demonstration with the whole path (`path`). A path that stops early keeps what it has.
net: pih_learn_context
uses:
  events: [skill.done, skill.failed]
  functions: [context]
  actions: [approach, settle, observe, insert]
places:
  s1_approach: {tokens: [{labels: [], path: []}], action: approach}
  s1_settle: {action: settle}
  s1_observe: {action: observe}
  s2_insert: {action: insert}
  s3_learn: {subnet: learning}
  inserted: {final: success}
  failed: {final: failed}
transitions:
  t1_contact: {in: [s1_approach], out: [s1_settle], on: skill.done, guard: "event.contact"}
  t1_no_contact: {in: [s1_approach], out: [failed], on: skill.done, guard: "not event.contact"}
  t1_settled: {in: [s1_settle], out: [s1_observe], on: skill.done, set: {failure_wrench: "event.wrench"}}
  t1_observed:
    in: [s1_observe]
    out: [s2_insert]
    on: skill.done
    set:
      labels: "[context('failure_context', event.observation).level[1]] + ([context('failure_context', event.observation).level[2]] if context('failure_context', event.observation).level[2] is not None else [])"
      path: "[context('failure_context', event.observation).level[1]] + ([context('failure_context', event.observation).level[2]] if context('failure_context', event.observation).level[2] is not None else []) + ([context('failure_context', event.observation).level[3]] if context('failure_context', event.observation).level[3] is not None else [])"
  t2_inserted: {in: [s2_insert], out: [inserted], on: skill.done, guard: "event.inserted"}
  t2_jammed: {in: [s2_insert], out: [s3_learn], on: skill.done, guard: "not event.inserted"}
  t3_solved: {in: [s3_learn], out: [inserted], on: solved}
  t3_unsolved: {in: [s3_learn], out: [failed], on: unsolved}
  f1: {in: [s1_approach], out: [failed], on: skill.failed}
  f1b: {in: [s1_settle], out: [failed], on: skill.failed}
  f1c: {in: [s1_observe], out: [failed], on: skill.failed}
  f2: {in: [s2_insert], out: [failed], on: skill.failed}
subnets:
  learning: {file: exception_learning.yaml}
