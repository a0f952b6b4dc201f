# The scripted teacher's steps in this demonstration (seconds from its first step), for scoring
# a segmentation only (lfd_data.phases); learning never reads this file.
format: lfd.teacher_phases
version: 1
demo_id: pp_b_03
task_name: pick_and_place
variant: ''
teacher_seed: 23
arm: left
source: recorded by lfd record from the sim bridge's /lfd/teacher_phases (speed 1)
phases:
- {name: reach_red, start: 0.0167, end: 2.7039}
- {name: grasp_lift, start: 2.5768, end: 4.4426}
- {name: return_home_1, start: 4.4007, end: 6.6419}
- {name: place, start: 6.021, end: 10.8727}
- {name: return_home_2, start: 10.7397, end: 14.0069}
