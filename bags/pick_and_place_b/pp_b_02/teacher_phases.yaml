# The scripted teacher's steps in this demonstration (seconds from its first step), for scoring
# a segmentation only (lfd_data.phases); learning never reads this file.
format: lfd.teacher_phases
version: 1
demo_id: pp_b_02
task_name: pick_and_place
variant: ''
teacher_seed: 22
arm: left
source: recorded by lfd record from the sim bridge's /lfd/teacher_phases (speed 1)
phases:
- {name: reach_red, start: 0.0083, end: 2.2344}
- {name: grasp_lift, start: 2.1459, end: 4.4391}
- {name: return_home_1, start: 4.3458, end: 6.2914}
- {name: place, start: 5.8272, end: 11.0311}
- {name: return_home_2, start: 10.9116, end: 14.118}
