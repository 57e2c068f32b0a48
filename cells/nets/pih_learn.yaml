# Seed 001's peg-in-hole (section VI): the demonstrated insertion policy, straight down, with
# the exception-learning loop where it fails. S1 approaches and presses (10 N, seed 001's
# threshold), S2 inserts; a jam hands the token, with the wrenches pressed at S1 (the
# failure's context), to the `learning` subnet (nets/exception_learning.yaml).
net: pih_learn
uses:
  events: [skill.done, skill.failed]
  actions: [approach, settle, insert]
places:
  s1_approach: {tokens: [{labels: [], path: []}], action: approach}   # no label path: strategies by context alone
  s1_settle: {action: settle}
  s2_insert: {action: insert}
  s3_learn: {subnet: learning}
  inserted: {final: success}
  failed: {final: failed}
transitions:
  t1_contact: {in: [s1_approach], out: [s1_settle], on: skill.done, guard: "event.contact"}
  t1_no_contact: {in: [s1_approach], out: [failed], on: skill.done, guard: "not event.contact"}
  t1_settled: {in: [s1_settle], out: [s2_insert], on: skill.done, set: {failure_wrench: "event.wrench"}}
  t2_inserted: {in: [s2_insert], out: [inserted], on: skill.done, guard: "event.inserted"}
  t2_jammed: {in: [s2_insert], out: [s3_learn], on: skill.done, guard: "not event.inserted"}
  t3_solved: {in: [s3_learn], out: [inserted], on: solved}
  t3_unsolved: {in: [s3_learn], out: [failed], on: unsolved}
  f1: {in: [s1_approach], out: [failed], on: skill.failed}
  f1b: {in: [s1_settle], out: [failed], on: skill.failed}
  f2: {in: [s2_insert], out: [failed], on: skill.failed}
subnets:
  learning: {file: exception_learning.yaml}
