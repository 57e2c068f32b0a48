# Seed 002's sequence (nets/pih_insert.yaml) with seed 001's loop where it gives up (issue 16):
# the same S1-S8, but when S8 gives up (six centering attempts and still jammed) the token,
# with the wrenches pressed at S1 (the failure's context), goes to the `learning` subnet
# (nets/exception_learning.yaml): a stored strategy near that context is generalised and
# executed, or a demonstration is asked for, stored and the peg inserted. Point a cell's
# `nets.learning` at this net (`cell run --learning`) to keep seed 002's policy and learn only
# what its recovery cannot do; the cell needs the loop's skills and a `learning:` block
# (cells/pih_single_arm.yaml has both).
net: pih_insert_learn
uses:                               # what the host provides (the controller does; see docs/cells.md)
  events: [skill.done, skill.failed]
  functions: [classify]
  actions: [approach, settle, tilt, lateral, align, insert]
places:
  s1_approach: {tokens: [{try: 0, adj: 0, labels: [], path: []}], action: approach}   # no label path: by context alone
  s1_settle: {action: settle}
  s2_orient: {action: {name: tilt, params: {direction_class: "=token.o"}}}
  s3_lateral: {action: {name: lateral, params: {direction_class: "=token.o"}}}
  s7_reorient: {action: {name: tilt, params: {direction_class: "=token.o"}}}
  s4_align: {action: align}
  s5_insert: {action: insert}
  s8_adjust: {subnet: recovery}
  s9_learn: {subnet: learning}
  inserted: {final: success}
  failed: {final: failed}
transitions:
  t1_contact: {in: [s1_approach], out: [s1_settle], on: skill.done, guard: "event.contact"}
  t1_no_contact: {in: [s1_approach], out: [failed], on: skill.done, guard: "not event.contact"}
  t1_classified:                      # the predicted class selects the orientation (Table 5)
    in: [s1_settle]
    out: [s2_orient]
    on: skill.done
    set: {o: "classify('orientation', event.wrench)", failure_wrench: "event.wrench"}
  t2_oriented: {in: [s2_orient], out: [s3_lateral], on: skill.done}
  t3_found: {in: [s3_lateral], out: [s4_align], on: skill.done, guard: "event.found"}
  t6_wrong_class:                     # eq. 14: o + 1 on the first retry, o - 1 on the second
    in: [s3_lateral]
    out: [s7_reorient]
    on: skill.done
    guard: "not event.found and token.try < 2"
    set: {try: "token.try + 1", o: "(token.o + 1) % 8 if token.try == 0 else (token.o + 6) % 8"}
  t6_give_up: {in: [s3_lateral], out: [failed], on: skill.done, guard: "not event.found and token.try >= 2"}
  t7_reoriented: {in: [s7_reorient], out: [s3_lateral], on: skill.done}
  t4_aligned: {in: [s4_align], out: [s5_insert], on: skill.done}
  t5_inserted: {in: [s5_insert], out: [inserted], on: skill.done, guard: "event.inserted"}
  t8_jammed: {in: [s5_insert], out: [s8_adjust], on: skill.done, guard: "not event.inserted"}
  t9_centered: {in: [s8_adjust], out: [inserted], on: centered}
  t9_gave_up: {in: [s8_adjust], out: [s9_learn], on: gave_up}   # S8 gave up: seed 001's loop
  t10_solved: {in: [s9_learn], out: [inserted], on: solved}
  t10_unsolved: {in: [s9_learn], out: [failed], on: unsolved}
  # a skill that fails (the driver refused a command, a motion timed out) ends the cycle
  f1: {in: [s1_approach], out: [failed], on: skill.failed}
  f1b: {in: [s1_settle], out: [failed], on: skill.failed}
  f2: {in: [s2_orient], out: [failed], on: skill.failed}
  f3: {in: [s3_lateral], out: [failed], on: skill.failed}
  f7: {in: [s7_reorient], out: [failed], on: skill.failed}
  f4: {in: [s4_align], out: [failed], on: skill.failed}
  f5: {in: [s5_insert], out: [failed], on: skill.failed}
subnets:
  recovery: {file: pih_recovery.yaml}
  learning: {file: exception_learning.yaml}
