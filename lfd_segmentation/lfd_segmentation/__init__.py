"""BP-AR-HMM segmentation of demonstrations into motion categories (Niekum 2013 Ch. 4.4.2, 5.3.1): core library, ROS service/action node and command line."""
