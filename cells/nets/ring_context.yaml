# Seed 000's copper ring (section 3.3, 4.3): the programmed policy goes straight down until the
# force passes 10 N; at the stop the cell observes the outcome (a camera snapshot and the
# wrenches) and a `pct` forest names its context, a label path of the ring's hierarchy (none /
# bad_part / x, y -> x+, x-, y+, y- -> 1..10 mm). `none`: the ring is in. `bad_part`: a bent
# ring; it goes up, over to the bin and is let go (the outcome `rejected`, which is the cycle's
# success when the part was bad). Any other path: the slot is displaced; the ring lifts, moves
# by the classified offset and goes down again, or searches along the named direction when the
# size is not known; at most two corrections (as nets/pih_context.yaml).
# A ring that went more than 15 mm deep (TCP below z = 19 mm: the tip is 35 mm past the TCP;
# seated, the TCP is at 15 mm, a bent ring's lug on the rim holds it at 22.5 mm) is in.
#   s1 press down to 10 N, s1 settle, s2 observe -> context; s3 lift, s4 shift by the context;
#   s5 search along the context's direction; s6 reject: lift, to the bin, release.
net: ring_context
uses:
  events: [skill.done, skill.failed]
  functions: [context]
  actions: [approach, settle, observe, lift, shift, search, reject_lift, to_bin, release]
places:
  s1_approach: {tokens: [{tries: 0, dx: 0.0, dy: 0.0, z: 1.0, toward: 0.0}], action: approach}
  s1_settle: {action: settle}
  s2_observe: {action: observe}
  s3_lift: {action: lift}
  s4_shift: {action: {name: shift, params: {offset: "=[token.dx, token.dy, 0.0]"}}}
  s5_search: {action: {name: search, params: {toward_deg: "=token.toward"}}}
  s6_reject: {action: reject_lift}
  s6_to_bin: {action: to_bin}
  s6_release: {action: release}
  inserted: {final: success}
  rejected: {final: rejected}
  failed: {final: failed}
transitions:
  t1_contact: {in: [s1_approach], out: [s1_settle], on: skill.done, guard: "event.contact", set: {z: "event.pose[2]"}}
  t1_no_contact: {in: [s1_approach], out: [failed], on: skill.done, guard: "not event.contact"}
  t1_settled: {in: [s1_settle], out: [s2_observe], on: skill.done}
  t2_in:                              # the context says no error: the peg is in the hole
    in: [s2_observe]
    out: [inserted]
    on: skill.done
    guard: "token.z < 0.019 or context('failure_context', event.observation).path == 'none'"
  t2_correct:                         # an error of known direction and size: move by it
    in: [s2_observe]
    out: [s3_lift]
    on: skill.done
    guard: "token.z >= 0.019 and context('failure_context', event.observation).path != 'none' and context('failure_context', event.observation).level[3] is not None and token.tries < 2"
    set:
      tries: "token.tries + 1"
      # x/x-/6: the hole is 6 mm toward -x of where the policy expected it
      dx: "(0.001 * float(context('failure_context', event.observation).level[3] or 0) * (1 if context('failure_context', event.observation).level[2] == 'x+' else -1)) if context('failure_context', event.observation).level[1] == 'x' else 0.0"
      dy: "(0.001 * float(context('failure_context', event.observation).level[3] or 0) * (1 if context('failure_context', event.observation).level[2] == 'y+' else -1)) if context('failure_context', event.observation).level[1] == 'y' else 0.0"
  t2_search:                          # the direction, not the size: search along it
    in: [s2_observe]
    out: [s5_search]
    on: skill.done
    guard: "token.z >= 0.019 and context('failure_context', event.observation).path != 'none' and context('failure_context', event.observation).level[3] is None and context('failure_context', event.observation).level[2] is not None and token.tries < 2"
    set:
      tries: "token.tries + 1"
      toward: "0.0 if context('failure_context', event.observation).level[2] == 'x+' else 90.0 if context('failure_context', event.observation).level[2] == 'y+' else 180.0 if context('failure_context', event.observation).level[2] == 'x-' else 270.0"
  t2_give_up:                         # two corrections spent, or not even a direction
    in: [s2_observe]
    out: [failed]
    on: skill.done
    guard: "token.z >= 0.019 and context('failure_context', event.observation).path not in ('none', 'bad_part') and (token.tries >= 2 or context('failure_context', event.observation).level[2] is None)"
  t2_reject:                          # a bent ring: to the bin
    in: [s2_observe]
    out: [s6_reject]
    on: skill.done
    guard: "token.z >= 0.019 and context('failure_context', event.observation).path == 'bad_part'"
  t6_lifted: {in: [s6_reject], out: [s6_to_bin], on: skill.done}
  t6_over_bin: {in: [s6_to_bin], out: [s6_release], on: skill.done}
  t6_released: {in: [s6_release], out: [rejected], on: skill.done}
  t3_lifted: {in: [s3_lift], out: [s4_shift], on: skill.done}
  t4_shifted: {in: [s4_shift], out: [s1_approach], on: skill.done}
  t5_found: {in: [s5_search], out: [s1_approach], on: skill.done, guard: "event.found"}
  t5_missed: {in: [s5_search], out: [failed], on: skill.done, guard: "not event.found"}
  f1: {in: [s1_approach], out: [failed], on: skill.failed}
  f1b: {in: [s1_settle], out: [failed], on: skill.failed}
  f2: {in: [s2_observe], out: [failed], on: skill.failed}
  f3: {in: [s3_lift], out: [failed], on: skill.failed}
  f4: {in: [s4_shift], out: [failed], on: skill.failed}
  f5: {in: [s5_search], out: [failed], on: skill.failed}
  f6: {in: [s6_reject], out: [failed], on: skill.failed}
  f6b: {in: [s6_to_bin], out: [failed], on: skill.failed}
  f6c: {in: [s6_release], out: [failed], on: skill.failed}
