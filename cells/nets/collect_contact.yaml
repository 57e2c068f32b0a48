# Seed 002's acquisition protocol (section 4.2): approach slowly until the first contact,
# stop, wait 1-2 s for the force to settle, record both sensors' F/T. `cell collect` runs this
# net once per sample with a known injected error and stores the settled wrenches.
net: collect_contact
uses:
  events: [skill.done, skill.failed]
  actions: [approach, settle]
places:
  c1_approach: {tokens: 1, action: approach}
  c2_settle: {action: settle}
  recorded: {final: success}
  missed: {final: failed}
transitions:
  c1_contact: {in: [c1_approach], out: [c2_settle], on: skill.done, guard: "event.contact"}
  c1_no_contact: {in: [c1_approach], out: [missed], on: skill.done, guard: "not event.contact"}
  c2_settled: {in: [c2_settle], out: [recorded], on: skill.done}
  c1_failed: {in: [c1_approach], out: [missed], on: skill.failed}
  c2_failed: {in: [c2_settle], out: [missed], on: skill.failed}
