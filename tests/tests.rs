//! The integration tests, one binary (as ripgrep keeps them): each area is a module, so the
//! project links OpenCV and ONNX Runtime into one test executable instead of one per file.
//! Each module's `//!` says where its independent expectations come from.

mod common;
mod sourcecheck;

mod assess_arm7;
mod assess_given_3d;
mod assess_math;
mod batch;
mod cli_assess;
mod damage;
mod experiment;
mod keypoints_json_capture;
mod kinematics;
mod layout;
mod manipulability;
mod manipulability_props;
mod openpose_conversion;
mod openpose_decode;
mod openpose_json;
mod planar_cli;
mod pose_blazepose;
mod report;
mod sigma;
mod smoke;
mod source_faults;
mod source_image_folder;
mod source_librealsense;
mod source_mutation;
mod source_realsense;
mod source_ros2_driver;
mod source_rosbag2;
mod source_skip_pixels;
mod synth;
