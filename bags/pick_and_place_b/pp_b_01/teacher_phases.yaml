# The scripted teacher's steps in this demonstration (seconds from its first step), for scoring
# a segmentation only (lfd_data.phases); learning never reads this file.
format: lfd.teacher_phases
version: 1
demo_id: pp_b_01
task_name: pick_and_place
variant: ''
teacher_seed: 21
arm: left
source: recorded by lfd record from the sim bridge's /lfd/teacher_phases (speed 1)
phases:
- {name: reach_red, start: 0.6083, end: 2.7533}
- {name: grasp_lift, start: 2.6835, end: 4.6107}
- {name: return_home_1, start: 4.5152, end: 6.7681}
- {name: place, start: 6.165, end: 11.7959}
- {name: return_home_2, start: 11.6519, end: 15.2647}
