# The scripted teacher's steps in this demonstration (seconds from its first step), for scoring
# a segmentation only (lfd_data.phases); learning never reads this file.
format: lfd.teacher_phases
version: 1
demo_id: pp_b_04
task_name: pick_and_place
variant: ''
teacher_seed: 24
arm: left
source: recorded by lfd record from the sim bridge's /lfd/teacher_phases (speed 1)
phases:
- {name: reach_red, start: 0.0083, end: 2.191}
- {name: grasp_lift, start: 2.1433, end: 4.2113}
- {name: return_home_1, start: 4.0724, end: 6.058}
- {name: place, start: 5.4877, end: 10.2161}
- {name: return_home_2, start: 10.031, end: 12.5481}
